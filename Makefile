# Wrappers around CMake. `make demo` and `make test` do all set-up on a fresh Debian 12 machine.
BUILD      ?= build
BUILD_ASAN ?= build-asan
JOBS       ?= $(shell nproc)
CMAKE_ARGS ?=
BENCH_FILTER ?= .

.PHONY: all deps configure build test test-asan demo bench fuzz clean

all: build

deps:
	@bash scripts/install-deps.sh

$(BUILD)/CMakeCache.txt:
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_ARGS)

configure: deps $(BUILD)/CMakeCache.txt

build: configure
	cmake --build $(BUILD) -j $(JOBS)

test: build
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

$(BUILD_ASAN)/CMakeCache.txt:
	cmake -S . -B $(BUILD_ASAN) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DORTHOSIM_SANITIZE=ON \
	      -DCMAKE_CXX_FLAGS_RELWITHDEBINFO='-O1 -g1 -DNDEBUG' -DORTHOSIM_BUILD_BENCH=OFF $(CMAKE_ARGS)

# Leak checking is off: the prebuilt Open3D/TBB runtimes keep process-lifetime allocations.
test-asan: deps $(BUILD_ASAN)/CMakeCache.txt
	cmake --build $(BUILD_ASAN) -j $(JOBS)
	cd $(BUILD_ASAN) && ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 \
	  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 ctest --output-on-failure -j $(JOBS)

demo: build
	./$(BUILD)/orthosim demo --out out/demo

# Every benchmark executable writes its own JSON; bench.json gathers them under their names.
bench: build
	@set -e; first=1; printf '{\n' > $(BUILD)/bench.json.tmp; \
	for b in $(BUILD)/bench_*; do \
	  name=$$(basename $$b); echo "== $$name" >&2; \
	  OMP_NUM_THREADS=1 $$b --benchmark_filter='$(BENCH_FILTER)' --benchmark_out=$(BUILD)/$$name.json \
	     --benchmark_out_format=json --benchmark_counters_tabular=true; \
	  if [ $$first -eq 0 ]; then printf ',\n' >> $(BUILD)/bench.json.tmp; fi; first=0; \
	  printf '"%s": ' $$name >> $(BUILD)/bench.json.tmp; cat $(BUILD)/$$name.json >> $(BUILD)/bench.json.tmp; \
	done; printf '}\n' >> $(BUILD)/bench.json.tmp; mv $(BUILD)/bench.json.tmp $(BUILD)/bench.json; \
	echo "benchmarks written to $(BUILD)/bench.json" >&2

# libFuzzer with ASan + UBSan (clang). Each target runs FUZZ_SECONDS on a working copy of its
# corpus; new inputs that add coverage are merged back, minimised, into tests/fuzz/corpus/<t>/.
FUZZ_SECONDS ?= 60
BUILD_FUZZ   ?= build-fuzz
fuzz:
	@ORTHOSIM_EXTRA_PACKAGES="clang libclang-rt-14-dev" bash scripts/install-deps.sh
	cmake -S . -B $(BUILD_FUZZ) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
	      -DORTHOSIM_FUZZ=ON -DORTHOSIM_SANITIZE=ON -DORTHOSIM_BUILD_BENCH=OFF $(CMAKE_ARGS)
	cmake --build $(BUILD_FUZZ) -j $(JOBS) --target $$(for f in tests/fuzz/*.cpp; do printf 'fuzz_%s ' $$(basename $$f .cpp); done)
	@set -e; for f in tests/fuzz/*.cpp; do t=$$(basename $$f .cpp); \
	  mkdir -p tests/fuzz/corpus/$$t $(BUILD_FUZZ)/work/$$t; \
	  echo "== fuzz_$$t for $(FUZZ_SECONDS) s" >&2; \
	  ASAN_OPTIONS=detect_leaks=0 ./$(BUILD_FUZZ)/fuzz_$$t -max_total_time=$(FUZZ_SECONDS) -max_len=65536 \
	    -artifact_prefix=$(BUILD_FUZZ)/work/$$t- $(BUILD_FUZZ)/work/$$t tests/fuzz/corpus/$$t; \
	  ASAN_OPTIONS=detect_leaks=0 ./$(BUILD_FUZZ)/fuzz_$$t -merge=1 tests/fuzz/corpus/$$t $(BUILD_FUZZ)/work/$$t; \
	done

clean:
	rm -rf $(BUILD) $(BUILD_ASAN) build-fuzz
