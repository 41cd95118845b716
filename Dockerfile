# The sweep image: `orchestrator sweep` and `orchestrator merge` (and the
# pipeline's stage binaries, for `sweep --pipeline`), on a slim Debian with
# the plots' font. Used by deploy/k8s/ (deploy/k8s/render.py --image ...).
#
#   docker build -t quadpipe/orchestrator:0.1.0 .
#   docker run --rm -v "$PWD/out:/data" quadpipe/orchestrator:0.1.0 \
#       orchestrator sweep /opt/quadpipe/sweeps/robustness.toml --runs 8 --out /data/smoke
#
# Not built in this project's CI: its machines reach no registry of base
# images (see README, "Sweeps on a cluster").

# --- build: the release binaries, with the toolchain of Cargo.toml's rust-version or later.
FROM rust:1.89-bookworm AS build
# iceoryx2's build runs bindgen, which needs libclang.
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libclang-dev \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p quad-orchestrator -p quad-plant -p quad-estimator -p quad-controller

# --- runtime: the binaries side by side (the orchestrator finds the stage
# binaries next to itself), the font, the sweep specs.
FROM debian:bookworm-slim AS runtime
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends fonts-dejavu-core \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/orchestrator /src/target/release/plant \
     /src/target/release/estimator /src/target/release/controller /usr/local/bin/
COPY sweeps/ /opt/quadpipe/sweeps/
# The font check of `sweep`/`merge` passes here (fonts-dejavu-core's file).
ENV QUAD_PLOT_FONT=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
RUN useradd --uid 10001 --create-home quadpipe
USER 10001
WORKDIR /data
CMD ["orchestrator", "--help"]
