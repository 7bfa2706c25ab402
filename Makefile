# kinetrace — the two commands: `make demo` and `make test`. Everything else is a step of those.
BUILD_DIR ?= build
JOBS ?= 2
CMAKE_FLAGS ?=

.PHONY: all deps bench-deps bench configure build build-app test demo fuzz sanitize install format clean

all: build

deps:
	@bash scripts/install-deps.sh

# Also the packages of the scipy comparison scripts in bench/.
bench-deps:
	@bash scripts/install-deps.sh --bench

# Benchmarks and comparison tables (numbers go into bench/README.md).
bench: bench-deps build
	@$(BUILD_DIR)/bench/kt_bench --benchmark_min_time=1
	@$(BUILD_DIR)/bench/kt_pezzack_table

configure:
	@cmake -S . -B $(BUILD_DIR) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS) --log-level=WARNING

# Everything: libraries, the command line, tests, benchmarks.
build: deps configure
	@cmake --build $(BUILD_DIR) -j$(JOBS)

# Only the command line and the libraries it links (what the demo needs).
build-app: deps configure
	@cmake --build $(BUILD_DIR) -j$(JOBS) --target kinetrace

test: build
	@cd $(BUILD_DIR) && ctest --output-on-failure -j$(JOBS)

demo: build-app
	@$(BUILD_DIR)/apps/kinetrace demo --out $(BUILD_DIR)/demo

# Address + undefined-behaviour sanitizers over the whole test suite.
sanitize: deps
	@cmake -S . -B build-sanitize -DCMAKE_BUILD_TYPE=Debug -DKT_SANITIZE=address,undefined -DKT_BUILD_BENCH=OFF $(CMAKE_FLAGS)
	@cmake --build build-sanitize -j$(JOBS)
	@cd build-sanitize && ctest --output-on-failure -j$(JOBS)

# libFuzzer targets, each run for FUZZ_SECONDS (default 60) on its corpus in fuzz/corpus/.
FUZZ_SECONDS ?= 60
fuzz: deps
	@cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
	  -DKT_FUZZ=ON -DKT_BUILD_TESTS=OFF -DKT_BUILD_BENCH=OFF $(CMAKE_FLAGS)
	@cmake --build build-fuzz -j$(JOBS)
	@bash fuzz/run-all.sh build-fuzz $(FUZZ_SECONDS)

install: build
	@cmake --install $(BUILD_DIR) --prefix $(or $(PREFIX),/usr/local)

format:
	@git ls-files '*.cc' '*.h' | xargs clang-format -i

clean:
	@rm -rf $(BUILD_DIR) build-sanitize build-fuzz
