# shiwa: `make demo` runs the main job, `make test` runs all the tests.
# Both install what they need: uv (via pip), the Python environment, Debian packages for
# offscreen rendering and browser tests (when run as root), and the web viewer's npm packages.

PY      ?= python3
UV      := $(PY) -m uv
RUN     := $(UV) run --frozen
APT_PKGS := libegl1 libgl1 libgl1-mesa-dri chromium redis-server
WEB_STATIC := src/shiwa/serve/static/index.html

.PHONY: demo test test-python bench serve setup system web testvectors solver-basis clean

demo: setup web
	$(RUN) shiwa demo --out out

test: setup web testvectors
	$(RUN) pytest
	@if [ -f web/package.json ]; then cd web && npm test; fi

test-python: setup
	$(RUN) pytest

bench: setup web
	$(RUN) shiwa bench

serve: setup web
	$(RUN) shiwa serve

setup: .venv/.installed system

.venv/.installed: pyproject.toml uv.lock
	@$(PY) -m uv --version >/dev/null 2>&1 || $(PY) -m pip install --quiet uv
	$(UV) sync --frozen --all-extras
	@touch $@

# Debian packages: EGL/Mesa for the offscreen renderer, chromium for the browser tests,
# redis-server for the live relay's fan-out tests.
system:
	@missing=""; for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else echo "note: missing Debian packages:$$missing (run as root, or install them; renders fall back to matplotlib)"; fi; \
	fi

# The web viewer, built into the Python package so `shiwa serve` needs no Node at run time.
# npm packages are (re)installed whenever the lock file changes.
web: $(WEB_STATIC)
web/node_modules/.installed: web/package-lock.json
	cd web && npm ci --no-audit --no-fund
	@touch $@
$(WEB_STATIC): web/node_modules/.installed $(shell find web/src web/index.html web/package.json web/vite.config.ts web/tsconfig.json 2>/dev/null)
	cd web && npm run build

# Test vectors shared by the Python reference and the viewer's TypeScript (checked by vitest).
testvectors: setup
	@if [ -d web ]; then mkdir -p web/test/fixtures && $(RUN) shiwa testvectors --out web/test/fixtures/vectors.json; fi

# the expression solver's observed basis (renders of shiwa faces, tracked): rebuild after the
# rig's muscles change; a few minutes on a CPU, needs the render and track extras
solver-basis: setup
	$(RUN) python -m shiwa.track.observed --out src/shiwa/track/data/observed_basis.npz

clean:
	rm -rf out .venv web/node_modules web/dist src/shiwa/serve/static
