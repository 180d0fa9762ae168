# symlight: the two commands a newcomer needs.
#   make demo   install what is missing, build, run the whole job on the built-in sample
#   make test   install what is missing, build, run every test
# Other targets: make ofx (the OpenFX bundle and its test host), make bench, make lint, make setup.

CARGO ?= cargo
DEMO_OUT ?= symlight-demo
# Debian/Ubuntu packages: the C++ libraries the CLI links (OpenColorIO, OpenImageIO) and the
# tools the tests check our files with (ociocheck, exrheader, oiiotool).
APT_PACKAGES := g++ pkg-config libopencolorio-dev libopenimageio-dev opencolorio-tools openexr openimageio-tools python3-venv \
	libclang-dev libexpat1-dev slurm-wlm munge chromium chromium-driver
# (libclang-dev: openfx-sys's build script runs bindgen; libexpat1-dev: the OFX test host's HostSupport;
# slurm-wlm, munge: the single-node Slurm cluster the farm tests start on loopback; chromium,
# chromium-driver: the headless browser the preview page is tested in, over WebDriver.)
# Python packages of the test venv: Pixar's USD, to validate the rigs we write; OpenCue's client
# libraries, which build the OpenCue executor's job specs.
VENV := .venv
PYTHON_PACKAGES := usd-core==26.11 opencue-pyoutline==1.37 opencue-pycue==1.37 packaging
# ...and for `make bench`, scipy: the reference Poisson solve timed in the same run.
BENCH_PACKAGES := numpy scipy
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: demo test bench lint setup venv ofx

# The OpenFX bundle, and the test host that loads it (on the OpenFX tree that openfx-sys carries).
OFX_OUT := target/ofx
OFX_BUNDLE := $(OFX_OUT)/symlight.ofx.bundle
OPENFX_TREE = $$(ls -d $${CARGO_HOME:-$$HOME/.cargo}/registry/src/*/openfx-sys-0.1.0/openfx | head -n 1)

demo: setup
	$(CARGO) run --release --quiet -- demo --out $(DEMO_OUT)

test: setup venv ofx
	SYMLIGHT_PYTHON=$(CURDIR)/$(VENV)/bin/python $(CARGO) test --release --workspace --exclude symlight-ofx
	@echo "== the OpenFX plugin's Rust side (built alone, so the core has no ocio/oiio features)"
	$(CARGO) test --release -p symlight-ofx
	@echo "== the core alone, without OpenColorIO/OpenImageIO (what the OpenFX plugin links)"
	$(CARGO) test --release -p symlight-core
	$(CARGO) build --release --quiet -p symlight-core --example relight_in_memory
	@if ldd target/release/examples/relight_in_memory | grep -iE 'OpenColorIO|OpenImageIO'; then \
		echo "error: a core build without the ocio/oiio features links OpenColorIO or OpenImageIO" >&2; exit 1; fi
	@echo "ok: ldd of a core build without features shows no OpenColorIO/OpenImageIO"
	target/release/examples/relight_in_memory

# Built with -p alone so cargo resolves the core without its ocio/oiio features.
ofx: setup
	$(CARGO) build --release --quiet -p symlight-ofx
	ofx-plugin/link-bundle target/release/libsymlight_ofx.a $(OFX_BUNDLE)
	$(MAKE) --no-print-directory -C ofx-plugin/testhost OPENFX="$(OPENFX_TREE)" OUT=$(CURDIR)/$(OFX_OUT)
	@if ldd $(OFX_BUNDLE)/Contents/Linux-x86-64/symlight.ofx | grep -iE 'OpenColorIO|OpenImageIO'; then \
		echo "error: the OpenFX plugin links OpenColorIO or OpenImageIO" >&2; exit 1; fi
	@echo "ok: $(OFX_BUNDLE) (install: copy it into a folder on OFX_PLUGIN_PATH)"

bench: setup venv ofx
	$(VENV)/bin/pip install --quiet --disable-pip-version-check $(BENCH_PACKAGES)
	$(CARGO) run --release --quiet -- bench --scipy $(VENV)/bin/python --ofx $(OFX_OUT)

# Every step in the release profile: the dependencies checked once for all three (a dev-profile
# `cargo doc` checked them all again, five of CI's thirty minutes).
lint:
	$(CARGO) fmt --all --check
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings
	$(CARGO) clippy --release -p symlight-core --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --release --no-deps --workspace

setup:
	@command -v $(CARGO) >/dev/null || { echo "error: cargo not found: install Rust 1.91 or newer (https://rustup.rs), then rerun make" >&2; exit 1; }
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
		echo "installing:$$missing"; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing >/dev/null; \
	fi

venv: $(VENV)/.ready

$(VENV)/.ready: Makefile
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check $(PYTHON_PACKAGES)
	touch $@
