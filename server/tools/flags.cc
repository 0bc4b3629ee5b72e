#include "server/tools/flags.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <sstream>

namespace atcsim {

void Flags::Define(const std::string& name, const std::string& default_value,
                   const std::string& help) {
  entries_[name] = Entry{default_value, default_value, help};
  order_.push_back(name);
}

void Flags::DefineSwitch(const std::string& name, const std::string& help) {
  Define(name, "false", help);
  entries_[name].is_switch = true;
}

bool Flags::Parse(int argc, char** argv, std::string* error) {
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      help_ = true;
      continue;
    }
    if (arg.rfind("--", 0) != 0) {
      *error = "unexpected argument '" + arg + "' (flags start with --)";
      return false;
    }
    std::string name = arg.substr(2), value;
    const size_t eq = name.find('=');
    bool has_value = false;
    if (eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    auto it = entries_.find(name);
    if (it == entries_.end()) {
      *error = "unknown flag --" + name + " (see --help)";
      return false;
    }
    if (it->second.is_switch) {
      if (has_value && value != "true" && value != "false") {
        *error = "switch --" + name + " takes no value, or =true or =false, not '" + value + "'";
        return false;
      }
      it->second.value = has_value ? value : "true";
      continue;
    }
    if (!has_value) {
      if (i + 1 >= argc) {
        *error = "flag --" + name + " needs a value";
        return false;
      }
      value = argv[++i];
    }
    it->second.value = value;
  }
  return true;
}

std::optional<int> Flags::ParseForMain(const char* program, int argc, char** argv) {
  std::string error;
  if (!Parse(argc, argv, &error)) {
    std::fprintf(stderr, "%s: %s\n", program, error.c_str());
    return 2;
  }
  if (help_requested()) {
    std::fputs(Help().c_str(), stdout);
    return 0;
  }
  return std::nullopt;
}

std::string Flags::Help() const {
  std::ostringstream os;
  os << usage_ << "\n\nFlags:\n";
  for (const std::string& name : order_) {
    const Entry& e = entries_.at(name);
    os << "  --" << name << " (default: " << (e.default_value.empty() ? "\"\"" : e.default_value)
       << ")\n      " << e.help << "\n";
  }
  return os.str();
}

const std::string& Flags::Get(const std::string& name) const { return entries_.at(name).value; }

Status Flags::GetInt(const std::string& name, long long* out) const {
  const std::string& v = Get(name);
  char* end = nullptr;
  errno = 0;
  const long long parsed = std::strtoll(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0' || errno != 0) {
    return InvalidField("--" + name, v, "must be an integer");
  }
  *out = parsed;
  return Status::Ok();
}

Status Flags::GetDouble(const std::string& name, double* out) const {
  const std::string& v = Get(name);
  char* end = nullptr;
  const double parsed = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0') return InvalidField("--" + name, v, "must be a number");
  *out = parsed;
  return Status::Ok();
}

Status Flags::GetIntList(const std::string& name, std::vector<long long>* out) const {
  out->clear();
  std::stringstream ss(Get(name));
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const long long parsed = std::strtoll(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0') {
      return InvalidField("--" + name, Get(name), "must be comma-separated integers");
    }
    out->push_back(parsed);
  }
  if (out->empty()) return InvalidField("--" + name, Get(name), "must not be empty");
  return Status::Ok();
}

}  // namespace atcsim
