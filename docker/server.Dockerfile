# atcsim-server image. Built from the repository root:
#   docker build -f docker/server.Dockerfile -t atcsim-server .
# The build stage runs the project's own tested setup script; the runtime stage keeps only the
# binary and the shared libraries it links.
FROM debian:12 AS build
# The image may run on another host than the one that builds it: the x86-64 baseline by default
# (the bits are the same at every level). --build-arg ATCSIM_X86_LEVEL=auto builds for AVX2.
ARG ATCSIM_X86_LEVEL=none
ENV ATCSIM_X86_LEVEL=${ATCSIM_X86_LEVEL}
WORKDIR /src
COPY . .
RUN bash scripts/setup.sh --no-python \
 && ctest --test-dir build --output-on-failure -j "$(nproc)"

FROM debian:12-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libzmq5 libprotobuf32 \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/build/atcsim-server /usr/local/bin/atcsim-server
EXPOSE 5555
# Inside a container the server must listen beyond loopback to be reachable from other services,
# and so it needs CURVE keys (python -m atcsim.curve makes them): its key pair and a directory
# of the clients' public keys, mounted at /keys (docker/compose.yaml does this).
ENTRYPOINT ["atcsim-server"]
CMD ["--bind", "tcp://0.0.0.0:5555", "--threads", "2", "--curve-secret", "/keys/server.key_secret", \
     "--authorized-clients", "/keys/clients"]
