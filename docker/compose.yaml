# One server and one learner that talks to it over the compose network:
#   docker compose -f docker/compose.yaml up --build
# and whether the server keeps the protocol (the compliance suite, from the learner image):
#   docker compose -f docker/compose.yaml run learner atcsim.compliance tcp://server:5555
services:
  server:
    build:
      context: ..
      dockerfile: docker/server.Dockerfile
    command: ["--bind", "tcp://0.0.0.0:5555", "--threads", "2"]
  learner:
    build:
      context: ..
      dockerfile: docker/learner.Dockerfile
    depends_on: [server]
    command: ["atcsim.evaluate", "--policy", "none", "--endpoint", "tcp://server:5555",
              "--scenarios", "100"]
