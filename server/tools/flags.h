// A small command-line parser for the project's binaries: `--name value` and `--name=value`, with
// a generated --help. Unknown flags and bad values are reported by name.
#ifndef ATCSIM_SERVER_TOOLS_FLAGS_H_
#define ATCSIM_SERVER_TOOLS_FLAGS_H_

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "server/core/status.h"

namespace atcsim {

// Declared flags with defaults and help text, then parsed values.
class Flags {
 public:
  // `usage` is printed first by --help.
  explicit Flags(std::string usage) : usage_(std::move(usage)) {}

  // Declares a flag with its default value (as text) and a one-line help.
  void Define(const std::string& name, const std::string& default_value, const std::string& help);

  // Declares a switch: false by default, true when given bare (--name), or --name=true|false.
  void DefineSwitch(const std::string& name, const std::string& help);

  // Parses argv. Returns false with `error` set for unknown flags or missing values; sets
  // help_requested() for --help / -h.
  bool Parse(int argc, char** argv, std::string* error);

  // Parse for a tool's main: nullopt to go on, or the status to exit with after printing the
  // help on stdout (0) or "program: error" on stderr (2).
  std::optional<int> ParseForMain(const char* program, int argc, char** argv);

  // True when --help was given.
  bool help_requested() const { return help_; }
  // The generated help text, with each flag's declared default (not a parsed value).
  std::string Help() const;

  // The value of a flag as text.
  const std::string& Get(const std::string& name) const;
  // The value as an integer / double / comma-separated integers; errors name the flag.
  Status GetInt(const std::string& name, long long* out) const;
  Status GetDouble(const std::string& name, double* out) const;
  Status GetIntList(const std::string& name, std::vector<long long>* out) const;
  // A switch's value.
  bool GetSwitch(const std::string& name) const { return Get(name) == "true"; }

 private:
  struct Entry {
    std::string value, default_value, help;
    bool is_switch = false;
  };
  std::string usage_;
  std::map<std::string, Entry> entries_;
  std::vector<std::string> order_;
  bool help_ = false;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_TOOLS_FLAGS_H_
