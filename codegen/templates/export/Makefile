# {{ P }}: builds the closed-loop example and the static library of the controller.
# Needs only a C99 compiler and libm.
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
CONTROLLER = controller.o defaults.o {{ P }}_ctrl_casadi.o
PLANT = plant.o {{ P }}_plant_casadi.o

all: example lib{{ P }}.a

example: example.o $(CONTROLLER) $(PLANT)
	$(CC) $(CFLAGS) -o $@ $^ -lm

lib{{ P }}.a: $(CONTROLLER)
	$(AR) rcs $@ $^

%.o: %.c
	$(CC) $(CFLAGS) -c -o $@ $<

clean:
	rm -f *.o example lib{{ P }}.a

.PHONY: all clean
