# {{ P }}: builds the closed-loop example and the static library of the controller.
# Needs only a C99 compiler and libm. Cross builds of the controller library:
#   make cortex-m4 | cortex-m7   arm-none-eabi-gcc (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi);
#                                prints code and data size and the stack depth of init and step
#   make aarch64                 aarch64-linux-gnu-gcc (Debian: gcc-aarch64-linux-gnu), the example
#                                as example-aarch64; run it with qemu-aarch64 -L /usr/aarch64-linux-gnu
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
CONTROLLER = controller.o defaults.o {{ P }}_ctrl_casadi.o{% if obs %} observer.o {{ obs.plant }}_observer_casadi.o{% endif %}

PLANT = plant.o {{ P }}_plant_casadi.o{% if obs %} sensors.o {{ obs.plant }}_sensors_casadi.o{% endif %}

CONTROLLER_SRC = $(CONTROLLER:.o=.c)
ARM_CC ?= arm-none-eabi-gcc
ARM_AR ?= arm-none-eabi-ar
ARM_SIZE ?= arm-none-eabi-size
ARM_CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic -mthumb
CPU_cortex-m4 = -mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard
CPU_cortex-m7 = -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard
AARCH64_CC ?= aarch64-linux-gnu-gcc

ifneq ($(filter cortex-m4 cortex-m7,$(MAKECMDGOALS)),)
ifeq ($(shell command -v $(ARM_CC) 2>/dev/null),)
$(error $(ARM_CC) not found: install the Debian packages gcc-arm-none-eabi and libnewlib-arm-none-eabi)
endif
endif
ifneq ($(filter aarch64,$(MAKECMDGOALS)),)
ifeq ($(shell command -v $(AARCH64_CC) 2>/dev/null),)
$(error $(AARCH64_CC) not found: install the Debian package gcc-aarch64-linux-gnu (and qemu-user to run it))
endif
endif

all: example lib{{ P }}.a

example: example.o $(CONTROLLER) $(PLANT)
	$(CC) $(CFLAGS) -o $@ $^ -lm

lib{{ P }}.a: $(CONTROLLER)
	$(AR) rcs $@ $^

%.o: %.c
	$(CC) $(CFLAGS) -c -o $@ $<

cortex-m4 cortex-m7: $(CONTROLLER_SRC) stack.awk
	@mkdir -p build-$@
	@for f in $(CONTROLLER_SRC); do \
	  $(ARM_CC) $(ARM_CFLAGS) $(CPU_$@) -fcallgraph-info=su -c -o build-$@/$${f%.c}.o $$f || exit 1; done
	@rm -f build-$@/lib{{ P }}.a && $(ARM_AR) rcs build-$@/lib{{ P }}.a $(addprefix build-$@/,$(CONTROLLER))
	@echo "$@: build-$@/lib{{ P }}.a"
	@$(ARM_SIZE) -t $(addprefix build-$@/,$(CONTROLLER))
	@awk -v roots="{{ P }}_init {{ P }}_step{% if obs %} {{ obs.plant }}_observer_init {{ obs.plant }}_observe{% if exact %} {{ P }}_observed_measurements{% endif %}{% endif %}" -f stack.awk $(addprefix build-$@/,$(CONTROLLER:.o=.ci))

aarch64: example-aarch64

example-aarch64: example.c $(CONTROLLER_SRC) $(PLANT:.o=.c)
	$(AARCH64_CC) $(CFLAGS) -o $@ $^ -lm

clean:
	rm -rf *.o example example-aarch64 lib{{ P }}.a build-cortex-m4 build-cortex-m7

.PHONY: all clean cortex-m4 cortex-m7 aarch64
