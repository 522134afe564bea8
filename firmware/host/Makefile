# Host build of the firmware's protocol core: frame.cpp and link.cpp from ../rovi, unchanged,
# against fake hardware (fake_hal.cpp).
#   make test                  unit tests over every protocol/vectors/*.json vector + session tests
#   make fuzz FUZZ_SECONDS=30  each libFuzzer target for FUZZ_SECONDS (fails on any crash or
#                              sanitizer report); new inputs go to build/, the seeds stay in corpus/
.PHONY: test fuzz clean
CXX      ?= g++
CLANGXX  ?= clang++
VECTORS  := ../../protocol/vectors
CORE     := ../rovi/frame.cpp ../rovi/link.cpp
HEADERS  := $(wildcard ../rovi/*.h) $(wildcard *.h)
WARN     := -Wall -Wextra -Wno-type-limits -Werror
SAN      := -fsanitize=address,undefined -fno-sanitize-recover=all
FUZZ_SECONDS ?= 30
FUZZERS  := frame link

build/host_tests: tests.cpp json.cpp fake_hal.cpp $(CORE) $(HEADERS)
	@mkdir -p build
	$(CXX) -std=c++11 -O1 -g $(WARN) $(SAN) -I../rovi -I. -o $@ tests.cpp json.cpp fake_hal.cpp $(CORE)

test: build/host_tests
	./build/host_tests $(VECTORS)

build/fuzz_frame: fuzz_frame.cpp ../rovi/frame.cpp $(HEADERS)
	@mkdir -p build
	$(CLANGXX) -std=c++11 -O1 -g $(WARN) -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -I../rovi -I. -o $@ fuzz_frame.cpp ../rovi/frame.cpp

build/fuzz_link: fuzz_link.cpp fake_hal.cpp $(CORE) $(HEADERS)
	@mkdir -p build
	$(CLANGXX) -std=c++11 -O1 -g $(WARN) -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -I../rovi -I. -o $@ fuzz_link.cpp fake_hal.cpp $(CORE)

# Each run logs to its own file, so two runs at once (two checkouts' worth of make) never mix.
fuzz: $(FUZZERS:%=build/fuzz_%)
	@for t in $(FUZZERS); do \
	  mkdir -p build/corpus-$$t; log=build/fuzz_$$t.$$$$.log; \
	  ./build/fuzz_$$t -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 -max_len=512 \
	    build/corpus-$$t corpus/$$t >$$log 2>&1 || { tail -60 $$log; echo "fuzz $$t: FAILED (log $$log)"; exit 1; }; \
	  runs=$$(sed -n 's/^stat::number_of_executed_units: *//p' $$log | tail -1); rm -f $$log; \
	  seeds=$$(ls corpus/$$t | wc -l); found=$$(ls build/corpus-$$t | wc -l); \
	  echo "fuzz $$t: $$runs executions in $(FUZZ_SECONDS) s, no crash; corpus $$seeds seeds in repo + $$found in build/corpus-$$t"; \
	done

clean:
	rm -rf build
