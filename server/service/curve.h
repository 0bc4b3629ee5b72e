// CURVE authentication's inputs: the server's key pair and the authorised clients' public keys,
// read from libzmq's key-file format (zcert: a `curve` section with `public-key` and, in a secret
// file, `secret-key`, each 40 characters of Z85). Server::EnableCurve runs the ZAP handler.
#ifndef ATCSIM_SERVER_SERVICE_CURVE_H_
#define ATCSIM_SERVER_SERVICE_CURVE_H_

#include <set>
#include <string>

#include "server/core/status.h"

namespace atcsim {

// A CURVE key pair, each key 32 bytes (decoded from Z85). `secret_key` is empty for a public
// key file.
struct CurveKeys {
  std::string public_key;
  std::string secret_key;
};

// Reads a key file; with need_secret, a secret key must be present too. Errors name the file and
// what is wrong with it.
Status ReadCurveKeyFile(const std::string& path, bool need_secret, CurveKeys* keys);

// The public keys (32 bytes each) of every file in `dir`; an unreadable file or one without a
// public key is an error naming it, and so is a directory without any key.
Status ReadAuthorizedClients(const std::string& dir, std::set<std::string>* public_keys);

// Z85 text of a 32-byte key, for logs.
std::string CurveKeyText(const std::string& key);

// Whether other machines can reach a ZeroMQ endpoint: a network transport (tcp, ws, udp, pgm,
// ...) on an address other than loopback. ipc and inproc stay on this machine; an unknown
// transport is left for the bind to refuse.
bool IsReachableFromOtherMachines(const std::string& endpoint);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_CURVE_H_
