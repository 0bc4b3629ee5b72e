// Status values returned by every fallible core, env and pool call. The core never throws across
// threads: errors travel as a code plus a message naming the field and the value that was wrong.
#ifndef ATCSIM_SERVER_CORE_STATUS_H_
#define ATCSIM_SERVER_CORE_STATUS_H_

#include <sstream>
#include <string>
#include <utility>

namespace atcsim {

// Error categories; the numeric values are part of the wire protocol (atcsim.v2.StatusCode).
enum class StatusCode : int {
  kOk = 0,
  kInvalidArgument = 1,     // a request or configuration field holds a bad value
  kNotFound = 2,            // an unknown pool, env or env name
  kFailedPrecondition = 3,  // a valid request in the wrong state (e.g. step before reset)
  kResourceExhausted = 4,   // over a configured cap or size limit
  kUnavailable = 5,         // the generator could not meet the requested density, or the
                            // machine has no shared memory to give
  kInternal = 6,            // a bug: should never be seen
  kProtocol = 7,            // undecodable bytes, wrong protocol version, unknown message
};

// Returns the stable upper-case name of a code, e.g. "INVALID_ARGUMENT".
const char* StatusCodeName(StatusCode code);

// A success flag or an error code with a human-readable message.
class Status {
 public:
  // Constructs an OK status.
  Status() = default;
  // Constructs a status with the given code and message.
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  // Constructs a status about one request or configuration field (see field()).
  Status(StatusCode code, std::string message, std::string field)
      : code_(code), message_(std::move(message)), field_(std::move(field)) {}

  // Returns an OK status.
  static Status Ok() { return Status(); }

  // True when the status carries no error.
  bool ok() const { return code_ == StatusCode::kOk; }
  // The error category.
  StatusCode code() const { return code_; }
  // The message; empty when ok().
  const std::string& message() const { return message_; }
  // The field the error is about, e.g. "make.num_envs"; empty when it is about no one field. A
  // client reacts to it without parsing the message (atcsim.v2.Status.field).
  const std::string& field() const { return field_; }
  // This status, about `field` (an OK status stays OK and about nothing).
  Status WithField(std::string field) const {
    return ok() ? *this : Status(code_, message_, std::move(field));
  }
  // This status with another message, its code and field kept (an OK status stays OK): for a
  // caller that adds context to an error it passes on.
  Status WithMessage(std::string message) const {
    return ok() ? *this : Status(code_, std::move(message), field_);
  }
  // "CODE: message", for logs.
  std::string ToString() const { return std::string(StatusCodeName(code_)) + ": " + message_; }

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
  std::string field_;
};

// Builds an error status about `field` with the message "field=value: why", so that the message
// and field() name the same field.
template <typename T>
Status FieldError(StatusCode code, const std::string& field, const T& value,
                  const std::string& why) {
  std::ostringstream os;
  os << field << "=" << value << ": " << why;
  return Status(code, os.str(), field);
}

// Builds an INVALID_ARGUMENT status that names a field and its offending value, in the message
// and as field().
template <typename T>
Status InvalidField(const std::string& field, const T& value, const std::string& why) {
  return FieldError(StatusCode::kInvalidArgument, field, value, why);
}

inline const char* StatusCodeName(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return "OK";
    case StatusCode::kInvalidArgument:
      return "INVALID_ARGUMENT";
    case StatusCode::kNotFound:
      return "NOT_FOUND";
    case StatusCode::kFailedPrecondition:
      return "FAILED_PRECONDITION";
    case StatusCode::kResourceExhausted:
      return "RESOURCE_EXHAUSTED";
    case StatusCode::kUnavailable:
      return "UNAVAILABLE";
    case StatusCode::kInternal:
      return "INTERNAL";
    case StatusCode::kProtocol:
      return "PROTOCOL";
  }
  return "UNKNOWN";
}

}  // namespace atcsim

// Evaluates an expression returning Status and returns it from the caller when it is an error.
#define ATCSIM_RETURN_IF_ERROR(expr)                 \
  do {                                               \
    ::atcsim::Status _atcsim_status = (expr);        \
    if (!_atcsim_status.ok()) return _atcsim_status; \
  } while (0)

#endif  // ATCSIM_SERVER_CORE_STATUS_H_
