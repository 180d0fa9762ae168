# symlight: the two commands a newcomer needs.
#   make demo   install what is missing, build, run the whole job on the built-in sample
#   make test   install what is missing, build, run every test
# Other targets: make bench, make lint, make setup.

CARGO ?= cargo
DEMO_OUT ?= symlight-demo
# Debian/Ubuntu packages the tests use to check our files with other people's tools.
APT_PACKAGES := openexr openimageio-tools
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: demo test bench lint setup

demo: setup
	$(CARGO) run --release --quiet -- demo --out $(DEMO_OUT)

test: setup
	$(CARGO) test --release --workspace

bench: setup
	$(CARGO) run --release --quiet -- bench

lint:
	$(CARGO) fmt --all --check
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --no-deps --workspace

setup:
	@command -v $(CARGO) >/dev/null || { echo "error: cargo not found: install Rust 1.85 or newer (https://rustup.rs), then rerun make" >&2; exit 1; }
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
		echo "installing:$$missing"; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing >/dev/null; \
	fi
