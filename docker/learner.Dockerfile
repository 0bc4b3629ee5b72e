# A learner image with the atcsim Python client (and the server binary, for embedded use).
#   docker build -f docker/learner.Dockerfile -t atcsim-learner .
FROM debian:12
WORKDIR /src
COPY . .
RUN bash scripts/setup.sh
ENV PATH=/src/.venv/bin:$PATH
ENTRYPOINT ["python", "-m"]
CMD ["atcsim.evaluate", "--help"]
