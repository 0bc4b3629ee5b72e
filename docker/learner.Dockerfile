# A learner image with the atcsim Python client (and the server binary, for embedded use).
#   docker build -f docker/learner.Dockerfile -t atcsim-learner .
FROM debian:12
WORKDIR /src
COPY . .
# Portable by default, like the server image (see docker/server.Dockerfile).
ARG ATCSIM_X86_LEVEL=none
ENV ATCSIM_X86_LEVEL=${ATCSIM_X86_LEVEL}
RUN bash scripts/setup.sh
ENV PATH=/src/.venv/bin:$PATH
ENTRYPOINT ["python", "-m"]
CMD ["atcsim.evaluate", "--help"]
