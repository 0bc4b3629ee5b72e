#include "server/core/status.h"

#include <catch2/catch.hpp>

namespace atcsim {
namespace {

TEST_CASE("InvalidField names the field in the message and as field()") {
  const Status status = InvalidField("make.num_envs", 0, "must be >= 1");
  CHECK(status.code() == StatusCode::kInvalidArgument);
  CHECK(status.message() == "make.num_envs=0: must be >= 1");
  CHECK(status.field() == "make.num_envs");
  CHECK(status.ToString() == "INVALID_ARGUMENT: make.num_envs=0: must be >= 1");
}

TEST_CASE("FieldError writes InvalidField's message with any code") {
  const Status status = FieldError(StatusCode::kResourceExhausted, "make.num_envs", 9u,
                                   "over the cap of 8 envs per pool");
  CHECK(status.code() == StatusCode::kResourceExhausted);
  CHECK(status.message() == "make.num_envs=9: over the cap of 8 envs per pool");
  CHECK(status.field() == "make.num_envs");
}

TEST_CASE("A status is about no field unless it is given one") {
  const Status plain(StatusCode::kUnavailable, "no room in /dev/shm");
  CHECK(plain.field().empty());
  SECTION("WithField keeps the code and message and sets the field") {
    const Status about = plain.WithField("make.shared_memory_slots");
    CHECK(about.code() == StatusCode::kUnavailable);
    CHECK(about.message() == "no room in /dev/shm");
    CHECK(about.field() == "make.shared_memory_slots");
    CHECK(plain.field().empty());  // a copy: the original is unchanged
  }
  SECTION("WithMessage keeps the code and field and replaces the message") {
    const Status about = plain.WithField("make.shared_memory_slots");
    const Status more = about.WithMessage("pool 3: no room in /dev/shm");
    CHECK(more.code() == StatusCode::kUnavailable);
    CHECK(more.message() == "pool 3: no room in /dev/shm");
    CHECK(more.field() == "make.shared_memory_slots");
    CHECK(about.message() == "no room in /dev/shm");  // a copy: the original is unchanged
    CHECK(Status::Ok().WithMessage("ignored").message().empty());
  }
  SECTION("an OK status stays OK and about nothing") {
    const Status ok = Status::Ok().WithField("make.shared_memory_slots");
    CHECK(ok.ok());
    CHECK(ok.field().empty());
    CHECK(ok.message().empty());
  }
}

}  // namespace
}  // namespace atcsim
