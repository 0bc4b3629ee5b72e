#include "server/service/curve.h"

#include <unistd.h>
#include <zmq.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

namespace atcsim {
namespace {

// A fresh directory under the system's temporary one, removed with the test.
struct TempDir {
  std::filesystem::path path;
  TempDir() {
    path = std::filesystem::temp_directory_path() /
           ("atcsim_curve_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::create_directories(path);
  }
  ~TempDir() { std::filesystem::remove_all(path); }
  std::string Write(const std::string& name, const std::string& text) const {
    std::ofstream((path / name).string()) << text;
    return (path / name).string();
  }
  static inline int counter = 0;
};

struct Pair {
  std::string public_z85, secret_z85;
};

Pair NewPair() {
  char pub[41], sec[41];
  REQUIRE(zmq_curve_keypair(pub, sec) == 0);
  return {pub, sec};
}

std::string KeyFile(const Pair& pair, bool with_secret) {
  std::string text = "#   ****  a key  ****\nmetadata\n    name = \"x\"\ncurve\n";
  text += "    public-key = \"" + pair.public_z85 + "\"\n";
  if (with_secret) text += "    secret-key = \"" + pair.secret_z85 + "\"\n";
  return text;
}

TEST_CASE("A key file gives its keys, decoded from Z85") {
  TempDir dir;
  const Pair pair = NewPair();
  CurveKeys keys;
  REQUIRE(ReadCurveKeyFile(dir.Write("k_secret", KeyFile(pair, true)), true, &keys).ok());
  CHECK(CurveKeyText(keys.public_key) == pair.public_z85);
  CHECK(CurveKeyText(keys.secret_key) == pair.secret_z85);
  REQUIRE(ReadCurveKeyFile(dir.Write("k", KeyFile(pair, false)), false, &keys).ok());
  CHECK(keys.secret_key.empty());
}

TEST_CASE("Key files that are not are refused naming the file and what is wrong") {
  TempDir dir;
  const Pair pair = NewPair();
  CurveKeys keys;
  SECTION("a public file where the secret is needed") {
    const std::string path = dir.Write("k", KeyFile(pair, false));
    const Status s = ReadCurveKeyFile(path, true, &keys);
    CHECK(s.message() == path + ": no secret-key (this is a public key file; give the secret one)");
  }
  SECTION("a key of the wrong length") {
    const std::string path = dir.Write("k", "curve\n    public-key = \"abc\"\n");
    CHECK(ReadCurveKeyFile(path, false, &keys).message() ==
          path + ": public-key is not a key of 40 Z85 characters");
  }
  SECTION("a key outside the curve section") {
    const std::string path =
        dir.Write("k", "metadata\n    public-key = \"" + pair.public_z85 + "\"\n");
    CHECK(ReadCurveKeyFile(path, false, &keys).message() ==
          path + ": no public-key in a curve section (libzmq's key-file format)");
  }
  SECTION("a missing file") {
    CHECK(ReadCurveKeyFile((dir.path / "none").string(), false, &keys).message() ==
          (dir.path / "none").string() + ": cannot be read");
  }
}

TEST_CASE("Authorised clients are every key file of the directory") {
  TempDir dir;
  const Pair a = NewPair(), b = NewPair();
  std::set<std::string> keys;
  CHECK(ReadAuthorizedClients(dir.path.string(), &keys).message() ==
        dir.path.string() + ": holds no client key file");
  dir.Write("a.key", KeyFile(a, false));
  dir.Write("b.key", KeyFile(b, false));
  REQUIRE(ReadAuthorizedClients(dir.path.string(), &keys).ok());
  CHECK(keys.size() == 2);
  CHECK(keys.count(std::string(32, '\0')) == 0);
  const std::string bad = dir.Write("c.key", "not a key\n");
  CHECK(ReadAuthorizedClients(dir.path.string(), &keys).message() ==
        bad + ": no public-key in a curve section (libzmq's key-file format)");
}

TEST_CASE("Other machines reach network transports on addresses other than loopback") {
  for (const char* e :
       {"ipc:///tmp/x.sock", "inproc://x", "tcp://127.0.0.1:5555", "tcp://127.1.2.3:0",
        "tcp://localhost:5555", "tcp://[::1]:5555", "nowhere://x", "no transport"}) {
    CHECK_FALSE(IsReachableFromOtherMachines(e));
  }
  for (const char* e :
       {"tcp://0.0.0.0:5555", "tcp://*:5555", "tcp://10.0.0.1:5555", "tcp://myhost:5555",
        "tcp://eth0:5555", "ws://0.0.0.0:80", "udp://10.0.0.1:5555", "tcp://127.0.0.1.evil:5555"}) {
    CHECK(IsReachableFromOtherMachines(e));
  }
}

}  // namespace
}  // namespace atcsim
