# Builds and runs the native core's unit tests on their own (no Python).
#   make test          build and run build/ls_tests
#   make asan          the same under AddressSanitizer + UBSan (clang or gcc)
CC      ?= cc
OPENBLAS_CFLAGS := $(shell pkg-config --cflags openblas 2>/dev/null)
OPENBLAS_LIBS   := $(shell pkg-config --libs openblas 2>/dev/null || echo -lopenblas)
CFLAGS  ?= -O2 -g
CFLAGS  += -std=c11 -Wall -Wextra -Iinclude $(OPENBLAS_CFLAGS) -D_POSIX_C_SOURCE=200809L
LDLIBS  += $(OPENBLAS_LIBS) -lm -lpthread

SRC   := $(wildcard src/*.c)
TESTS := $(wildcard tests/*.c)
HDRS  := $(wildcard include/*.h) $(wildcard src/*.h) tests/test.h

build/ls_tests: $(SRC) $(TESTS) $(HDRS)
	@mkdir -p build
	$(CC) $(CFLAGS) -o $@ $(SRC) $(TESTS) $(LDLIBS)

test: build/ls_tests
	./build/ls_tests

build/ls_tests_asan: $(SRC) $(TESTS) $(HDRS)
	@mkdir -p build
	$(CC) $(CFLAGS) -O1 -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined -o $@ $(SRC) $(TESTS) $(LDLIBS)

asan: build/ls_tests_asan
	./build/ls_tests_asan

clean:
	rm -rf build

.PHONY: test asan clean
