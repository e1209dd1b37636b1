# fenics-triad on Debian 13 (dolfinx 0.9.0). Build from the repository root:
#   docker build -f docker/Dockerfile -t fenics-triad .
# and run the quick scene into ./results/q on the host:
#   docker run --rm -v "$PWD/results:/opt/fenics-triad/results" fenics-triad \
#       run demos/gap_test_quick.toml --out results/q
# .dockerignore keeps the host's .venv and results out: setup.sh makes a clean venv here.
FROM debian:trixie-slim
ENV DEBIAN_FRONTEND=noninteractive OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
WORKDIR /opt/fenics-triad
COPY . .
# the same package list and set-up script as a bare machine (one source of truth)
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends \
        $(grep -v '^\s*#' scripts/debian-packages.txt) && rm -rf /var/lib/apt/lists/* \
    && bash scripts/setup.sh
ENV PATH=/opt/fenics-triad/.venv/bin:$PATH
ENTRYPOINT ["fenics-triad"]
CMD ["--help"]
