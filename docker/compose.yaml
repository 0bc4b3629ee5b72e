# One server, one learner that talks to it over the compose network, and a Ray cluster of two
# nodes (head and worker) for the experiment grid. The server admits only CURVE clients whose
# keys the `keys` service made (once, into the keys volume):
#   docker compose -f docker/compose.yaml up --build
# Whether the server keeps the protocol (the compliance suite, from the learner image):
#   docker compose -f docker/compose.yaml run learner atcsim.compliance tcp://server:5555
# The grid on the Ray cluster, its trials against the server, results in the runs volume
# (Tune's checkpoints need storage that every node sees):
#   docker compose -f docker/compose.yaml exec ray-head python -m atcsim.experiments \
#     --ray auto --endpoints tcp://server:5555 --out /runs/grid
x-learner-image: &learner-image
  build:
    context: ..
    dockerfile: docker/learner.Dockerfile
  image: atcsim-learner
x-client: &client
  <<: *learner-image
  depends_on:
    keys: {condition: service_completed_successfully}
    server: {condition: service_started}
  environment:
    ATCSIM_CURVE_SERVER_KEY: /keys/server.key
    ATCSIM_CURVE_CLIENT_KEY: /keys/learner.key_secret
  volumes: ["keys:/keys:ro", "runs:/runs"]
services:
  keys:
    <<: *learner-image
    entrypoint: ["sh", "-c"]
    command:
      - >-
        test -f /keys/server.key_secret ||
        (python -m atcsim.curve server --dir /keys &&
        python -m atcsim.curve learner --dir /keys &&
        mkdir -p /keys/clients && mv /keys/learner.key /keys/clients/)
    volumes: ["keys:/keys"]
  server:
    build:
      context: ..
      dockerfile: docker/server.Dockerfile
    depends_on:
      keys: {condition: service_completed_successfully}
    volumes: ["keys:/keys:ro"]
  learner:
    <<: *client
    command: ["atcsim.evaluate", "--policy", "none", "--endpoint", "tcp://server:5555",
              "--scenarios", "100"]
  ray-head:
    <<: *client
    entrypoint: ["ray"]
    command: ["start", "--head", "--port=6379", "--num-cpus=2", "--include-dashboard=false",
              "--block"]
  ray-worker:
    <<: *client
    depends_on: [ray-head]
    entrypoint: ["ray"]
    command: ["start", "--address=ray-head:6379", "--num-cpus=2", "--block"]
volumes:
  keys: {}
  runs: {}
