# Builds espeak-phonemes (GPL-3.0-or-later, see LICENSE). Needs libespeak-ng-dev.
CC ?= cc
CFLAGS ?= -O2 -Wall -Wextra

espeak-phonemes: espeak-phonemes.c
	$(CC) $(CFLAGS) -o $@ $< -lespeak-ng

clean:
	rm -f espeak-phonemes

.PHONY: clean
