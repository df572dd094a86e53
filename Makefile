# radar-ism: `make demo` builds the wasm package and serves the demo; `make test` runs every test.
# Both install what is missing first (idempotent, fast when everything is there).

SHELL := /bin/bash
export CARGO_TARGET_DIR ?= /var/cache/radar-ism/target
export XDG_RUNTIME_DIR ?= /tmp
export WASM_BINDGEN_TEST_TIMEOUT ?= 300
PORT ?= 8080
WASM_BINDGEN_VERSION := 0.2.130

.PHONY: setup demo test test-lane-native test-lane-wasm lint fmt-js npm test-native test-wasm-node test-wasm-browser test-node-cli test-e2e pkg pkg-node pkg-small site

setup:
	@bash scripts/setup.sh $(WASM_BINDGEN_VERSION)

# The browser packages (pkg/: CPU only; pkg-webgpu/: with burn-wgpu, loaded only where a
# WebGPU adapter exists) and the Node package (pkg-node/).
# wasm-strip removes the custom sections (function names for debuggers and profilers), which
# nothing loads at run time: -8% gzip for pkg/, -18% for pkg-webgpu/ (BENCHMARKS.md).
# `make test` builds pkg-webgpu/ with its tests' cheaper profile (Cargo.toml, `wasm-test`).
WEBGPU_PROFILE ?= --release
pkg: setup pkg-node
	wasm-pack build --target web --release --out-dir pkg
	wasm-strip pkg/radar_ism_bg.wasm
	wasm-pack build --target web $(WEBGPU_PROFILE) --out-dir pkg-webgpu --features wgpu
	wasm-strip pkg-webgpu/radar_ism_bg.wasm
	@ln -sfn ../pkg www/pkg
	@ln -sfn ../pkg-webgpu www/pkg-webgpu

# The size-optimised browser package (CPU only): smaller, slower; not what the demo loads.
pkg-small: setup
	wasm-pack build --target web --profile wasm-size --out-dir pkg-small
	wasm-strip pkg-small/radar_ism_bg.wasm
	@echo "pkg-small/radar_ism_bg.wasm: $$(stat -c %s pkg-small/radar_ism_bg.wasm) bytes, $$(gzip -9c pkg-small/radar_ism_bg.wasm | wc -c) gzip"

pkg-node: setup
	wasm-pack build --target nodejs --release --out-dir pkg-node
	wasm-strip pkg-node/radar_ism_bg.wasm

# A self-contained static site in dist/ (symlinks resolved), publishable on any static host.
site: pkg
	rm -rf dist && mkdir -p dist
	cp -rL www/index.html www/app.js www/worker.js www/style.css www/favicon.svg www/models www/samples www/pkg www/pkg-webgpu dist/
	rm -f dist/pkg*/.gitignore dist/pkg*/package.json dist/pkg*/README.md
	@echo "static site in dist/ ($$(du -sh dist | cut -f1)): serve it from any static host"

demo: pkg
	@echo "radar-ism demo: http://127.0.0.1:$(PORT)/"
	python3 -m http.server $(PORT) --bind 127.0.0.1 --directory www

# Two lanes at once, each line marked with its lane: the native one (the lint gate, then the
# native tests) and the wasm one (the wasm tests, the three packages, then the Node CLI's and
# the demo's tests on them). They build into different parts of the target dir (target/debug
# against target/release and target/wasm32-unknown-unknown/release), so neither waits on the
# other's lock, and each fills the core the other leaves idle: a cold build of burn is long
# chains of one crate at a time (BENCHMARKS.md, CI). `make -j1 <target>` runs one step alone.
test: setup node_modules/.package-lock.json
	$(MAKE) --no-print-directory -j2 test-lane-native test-lane-wasm

test-lane-native:
	@set -o pipefail; $(MAKE) --no-print-directory -j1 lint test-native 2>&1 | sed -u 's/^/[native] /'

test-lane-wasm:
	@set -o pipefail; $(MAKE) --no-print-directory -j1 WEBGPU_PROFILE="--profile wasm-test" \
	  test-wasm-node pkg test-wasm-browser test-node-cli test-e2e 2>&1 \
	  | sed -u 's/^/[wasm] /'

# The formatter (rustfmt.toml) and clippy with warnings as errors, natively over the workspace
# (the library, cli/ and lab/) and for wasm32 (the library and its wasm tests without WebGPU: the code behind `feature = "wgpu"` is a handful of
# lines, compiled by the browser tests, while clippy's own build of burn-wgpu and cubecl for
# wasm32 took 13 of a cold CI run's minutes, 2026-12-23).
# Then the API docs with warnings as errors (broken links, bad examples), and Prettier
# (.prettierrc.json) and ESLint (eslint.config.js), both pinned in package-lock.json, over the
# demo, the Node CLI, the JS tests and benchmarks (`make fmt-js` rewrites them in place).
lint: node_modules/.package-lock.json
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
	cargo clippy --target wasm32-unknown-unknown --lib --tests -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace
	node_modules/.bin/prettier --check $(JS_SOURCES)
	node_modules/.bin/eslint www tests/node tests/e2e benches eslint.config.js

JS_SOURCES = 'www/**/*.{js,mjs}' 'tests/{node,e2e}/**/*.mjs' 'benches/*.mjs' eslint.config.js

fmt-js: node_modules/.package-lock.json
	node_modules/.bin/prettier --write $(JS_SOURCES)

# The library's tests and those of the two command lines (cli/tests/, lab/tests/).
test-native:
	cargo test --workspace

# The wasm tests as `wasm-pack test --node` / `--headless --chrome` run them: `cargo test` for
# wasm32 with wasm-bindgen-test-runner as the target's runner, in Node or in headless Chromium
# through Debian's chromedriver (webdriver.json). Not through wasm-pack itself: its first step,
# `cargo build --tests`, builds every test target for wasm32 whatever `--test` asks, and so
# compiled the library's own unit tests (native ones, nothing to run in wasm) with thin LTO,
# 5-8 minutes of a core per build in the cold run of 2026-12-24 (BENCHMARKS.md, CI).
# Only the two test files that hold wasm tests are built (`wasm_tests_live_in_two_files` in
# tests/cross_platform.rs keeps them two); the browser's with the `wasm-test` profile, which
# pkg-webgpu/ shares in `make test` (Cargo.toml).
WASM_TEST = CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner cargo test --target wasm32-unknown-unknown
test-wasm-node: setup
	WASM_BINDGEN_TEST_ONLY_NODE=1 $(WASM_TEST) --release --test wasm_node

test-wasm-browser: setup
	WASM_BINDGEN_TEST_ONLY_WEB=1 CHROMEDRIVER="$$(command -v chromedriver)" $(WASM_TEST) --profile wasm-test --features wgpu --test wasm_browser

# The Node batch-inference CLI (www/cli.mjs) and the npm package under node's own test runner.
test-node-cli: npm
	node --test tests/node/

# The npm package (npm/radar-ism/: the web, WebGPU and Node builds behind one `exports`).
npm: pkg
	bash scripts/npm-package.sh

# The demo in headless Chromium (playwright-core from package-lock.json, Debian's browser);
# screenshots and measurements land in tests/e2e/artifacts/.
test-e2e: pkg node_modules/.package-lock.json
	node --test tests/e2e/

node_modules/.package-lock.json: package-lock.json
	npm ci --no-audit --no-fund
