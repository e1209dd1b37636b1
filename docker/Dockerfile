# fenics-triad on Debian 13 (dolfinx 0.9.0). Build from the repository root:
#   docker build -f docker/Dockerfile -t fenics-triad .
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
