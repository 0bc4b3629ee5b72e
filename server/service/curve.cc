#include "server/service/curve.h"

#include <zmq.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace atcsim {
namespace {

constexpr size_t kKeyBytes = 32;
constexpr size_t kZ85Chars = 40;

// The quoted value of `name = "..."` in the file's `curve` section, or empty if absent.
std::string CurveValue(const std::string& text, const std::string& name) {
  std::istringstream lines(text);
  std::string line;
  bool in_curve = false;
  while (std::getline(lines, line)) {
    const size_t start = line.find_first_not_of(" \t");
    if (start == std::string::npos || line[start] == '#') continue;
    if (start == 0) {  // a section name: the format indents the names inside a section
      in_curve = line.compare(0, 5, "curve") == 0;
      continue;
    }
    if (!in_curve || line.compare(start, name.size(), name) != 0) continue;
    const size_t open = line.find('"', start + name.size());
    const size_t close = open == std::string::npos ? open : line.find('"', open + 1);
    if (close == std::string::npos) return {};
    return line.substr(open + 1, close - open - 1);
  }
  return {};
}

Status DecodeKey(const std::string& path, const std::string& name, const std::string& z85,
                 std::string* key) {
  key->assign(kKeyBytes, '\0');
  if (z85.size() != kZ85Chars ||
      zmq_z85_decode(reinterpret_cast<uint8_t*>(key->data()), z85.c_str()) == nullptr) {
    return Status(StatusCode::kInvalidArgument,
                  path + ": " + name + " is not a key of 40 Z85 characters");
  }
  return Status::Ok();
}

// A dotted IPv4 literal in 127.0.0.0/8 (a name that merely starts with "127." is not one).
bool IsLoopbackIpv4(const std::string& host) {
  int parts = 0;
  size_t start = 0;
  while (start <= host.size()) {
    const size_t dot = std::min(host.find('.', start), host.size());
    const std::string part = host.substr(start, dot - start);
    if (part.empty() || part.size() > 3 ||
        part.find_first_not_of("0123456789") != std::string::npos || std::stoi(part) > 255) {
      return false;
    }
    if (parts == 0 && part != "127") return false;
    ++parts;
    start = dot + 1;
  }
  return parts == 4;
}

}  // namespace

Status ReadCurveKeyFile(const std::string& path, bool need_secret, CurveKeys* keys) {
  std::ifstream in(path);
  if (!in) return Status(StatusCode::kInvalidArgument, path + ": cannot be read");
  std::stringstream text;
  text << in.rdbuf();
  const std::string public_z85 = CurveValue(text.str(), "public-key");
  const std::string secret_z85 = CurveValue(text.str(), "secret-key");
  if (public_z85.empty()) {
    return Status(StatusCode::kInvalidArgument,
                  path + ": no public-key in a curve section (libzmq's key-file format)");
  }
  Status s = DecodeKey(path, "public-key", public_z85, &keys->public_key);
  if (!s.ok()) return s;
  keys->secret_key.clear();
  if (secret_z85.empty()) {
    if (need_secret) {
      return Status(StatusCode::kInvalidArgument,
                    path + ": no secret-key (this is a public key file; give the secret one)");
    }
    return Status::Ok();
  }
  return DecodeKey(path, "secret-key", secret_z85, &keys->secret_key);
}

Status ReadAuthorizedClients(const std::string& dir, std::set<std::string>* public_keys) {
  std::error_code error;
  std::filesystem::directory_iterator it(dir, error);
  if (error) return Status(StatusCode::kInvalidArgument, dir + ": " + error.message());
  public_keys->clear();
  for (const auto& entry : it) {
    if (!entry.is_regular_file()) continue;
    CurveKeys keys;
    Status s = ReadCurveKeyFile(entry.path().string(), /*need_secret=*/false, &keys);
    if (!s.ok()) return s;
    public_keys->insert(keys.public_key);
  }
  if (public_keys->empty()) {
    return Status(StatusCode::kInvalidArgument, dir + ": holds no client key file");
  }
  return Status::Ok();
}

std::string CurveKeyText(const std::string& key) {
  if (key.size() != kKeyBytes) return "(not a key)";
  char text[kZ85Chars + 1];
  zmq_z85_encode(text, reinterpret_cast<const uint8_t*>(key.data()), key.size());
  return text;
}

bool IsReachableFromOtherMachines(const std::string& endpoint) {
  const size_t sep = endpoint.find("://");
  if (sep == std::string::npos) return false;
  const std::string transport = endpoint.substr(0, sep);
  static const std::set<std::string> kNetwork = {"tcp",  "ws",   "wss",  "udp", "pgm",
                                                 "epgm", "norm", "tipc", "vmci"};
  if (kNetwork.count(transport) == 0) return false;
  if (transport != "tcp" && transport != "ws" && transport != "wss") return true;
  const size_t host_start = sep + 3;
  const size_t colon = endpoint.rfind(':');
  const std::string host =
      endpoint.substr(host_start, colon > host_start ? colon - host_start : std::string::npos);
  return !(IsLoopbackIpv4(host) || host == "localhost" || host == "[::1]" || host == "::1");
}

}  // namespace atcsim
