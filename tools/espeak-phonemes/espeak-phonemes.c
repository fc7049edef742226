/*
 * espeak-phonemes: speak one text with eSpeak NG and write the audio and the phoneme timings.
 *
 * Copyright (C) 2026 the bevy_voca authors
 *
 * This program is free software: you can redistribute it and/or modify it under the terms of the
 * GNU General Public License as published by the Free Software Foundation, either version 3 of the
 * License, or (at your option) any later version.
 *
 * This program is distributed in the hope that it will be useful, but WITHOUT ANY WARRANTY;
 * without even the implied warranty of MERCHANTABILITY or FITNESS FOR A PARTICULAR PURPOSE. See the
 * GNU General Public License for more details.
 *
 * You should have received a copy of the GNU General Public License along with this program. If
 * not, see <https://www.gnu.org/licenses/>.
 *
 * It links libespeak-ng (GPL-3.0-or-later) and is therefore a separate program: the bevy_voca
 * crates never link it, they run it as a subprocess and read the files it writes.
 *
 * Usage: espeak-phonemes VOICE RATE PITCH OUT.wav OUT.tsv TEXT
 *        espeak-phonemes --phonemes VOICE < lines
 *   VOICE  an eSpeak NG voice name, with an optional variant: en-us, en-us+f3, de+klatt4
 *   RATE   words per minute (80..450, 175 is normal)
 *   PITCH  base pitch 0..100 (50 is normal)
 *   OUT.wav  16-bit mono PCM at the synthesiser's rate (22050 Hz)
 *   OUT.tsv  one line per phoneme: start_s <TAB> end_s <TAB> IPA name; the first line is a header
 * With --phonemes it synthesises nothing: each line of standard input becomes one line of IPA
 * phonemes on standard output, words separated by spaces, phonemes within a word by "_".
 *
 * Phoneme events carry the time of the phoneme's start in the audio (ms). A phoneme ends where the
 * next phoneme begins, the last one at the end of the audio. Pauses come as phonemes with an empty
 * name; they and any stretch before the first phoneme are written as "_". Word and sentence events
 * are not boundaries: eSpeak NG reports a word's start before the silent closure of a voiceless stop
 * that begins it, and the phoneme event after that closure, so closing a phoneme at a word event
 * would cut the closure off from both sides.
 */
#include <espeak-ng/speak_lib.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
	double t;
	char name[9];
} Mark;

static int16_t *pcm = NULL;
static size_t pcm_len = 0, pcm_cap = 0;
static Mark *marks = NULL;
static size_t marks_len = 0, marks_cap = 0;

static void push_mark(double t, const char *name) {
	if (marks_len == marks_cap) {
		marks_cap = marks_cap ? 2 * marks_cap : 256;
		marks = realloc(marks, marks_cap * sizeof(Mark));
		if (!marks) { fprintf(stderr, "espeak-phonemes: out of memory\n"); exit(3); }
	}
	Mark *m = &marks[marks_len++];
	m->t = t;
	memset(m->name, 0, sizeof m->name);
	if (name) memcpy(m->name, name, strnlen(name, 8));
}

static int on_synth(short *wav, int n, espeak_EVENT *events) {
	if (wav && n > 0) {
		if (pcm_len + (size_t)n > pcm_cap) {
			pcm_cap = (pcm_len + (size_t)n) * 2;
			pcm = realloc(pcm, pcm_cap * sizeof(int16_t));
			if (!pcm) { fprintf(stderr, "espeak-phonemes: out of memory\n"); exit(3); }
		}
		memcpy(pcm + pcm_len, wav, (size_t)n * sizeof(int16_t));
		pcm_len += (size_t)n;
	}
	for (espeak_EVENT *e = events; e && e->type != espeakEVENT_LIST_TERMINATED; e++) {
		double t = e->audio_position / 1000.0;
		if (e->type == espeakEVENT_PHONEME) push_mark(t, e->id.string);
	}
	return 0;
}

static void put_u32(FILE *f, uint32_t v) {
	unsigned char b[4] = {v & 255, (v >> 8) & 255, (v >> 16) & 255, (v >> 24) & 255};
	fwrite(b, 1, 4, f);
}

static void put_u16(FILE *f, uint16_t v) {
	unsigned char b[2] = {v & 255, (v >> 8) & 255};
	fwrite(b, 1, 2, f);
}

static int write_wav(const char *path, int rate) {
	FILE *f = fopen(path, "wb");
	if (!f) return 0;
	uint32_t data = (uint32_t)(pcm_len * 2);
	fwrite("RIFF", 1, 4, f);
	put_u32(f, 36 + data);
	fwrite("WAVEfmt ", 1, 8, f);
	put_u32(f, 16);
	put_u16(f, 1);
	put_u16(f, 1);
	put_u32(f, (uint32_t)rate);
	put_u32(f, (uint32_t)rate * 2);
	put_u16(f, 2);
	put_u16(f, 16);
	fwrite("data", 1, 4, f);
	put_u32(f, data);
	for (size_t i = 0; i < pcm_len; i++) put_u16(f, (uint16_t)pcm[i]);
	return fclose(f) == 0;
}

static int phonemes_only(const char *voice) {
	if (espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, NULL, 0) <= 0) { fprintf(stderr, "espeak-phonemes: cannot initialise eSpeak NG\n"); return 1; }
	if (espeak_SetVoiceByName(voice) != EE_OK) { fprintf(stderr, "espeak-phonemes: unknown voice %s\n", voice); return 1; }
	char *line = NULL;
	size_t cap = 0;
	while (getline(&line, &cap, stdin) > 0) {
		line[strcspn(line, "\r\n")] = 0;
		const void *p = line;
		int first = 1;
		while (p != NULL) {
			const char *ph = espeak_TextToPhonemes(&p, espeakCHARS_UTF8, espeakPHONEMES_IPA | ('_' << 8));
			if (ph && *ph) {
				printf("%s%s", first ? "" : " ", ph);
				first = 0;
			}
		}
		printf("\n");
	}
	free(line);
	espeak_Terminate();
	return 0;
}

int main(int argc, char **argv) {
	if (argc == 3 && strcmp(argv[1], "--phonemes") == 0) return phonemes_only(argv[2]);
	if (argc != 7) {
		fprintf(stderr, "usage: %s VOICE RATE PITCH OUT.wav OUT.tsv TEXT\n       %s --phonemes VOICE < lines\n", argv[0], argv[0]);
		return 2;
	}
	const char *voice = argv[1], *wav_path = argv[4], *tsv_path = argv[5], *text = argv[6];
	int rate_wpm = atoi(argv[2]), pitch = atoi(argv[3]);
	int rate = espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, NULL, espeakINITIALIZE_PHONEME_EVENTS | espeakINITIALIZE_PHONEME_IPA);
	if (rate <= 0) { fprintf(stderr, "espeak-phonemes: cannot initialise eSpeak NG\n"); return 1; }
	if (espeak_SetVoiceByName(voice) != EE_OK) { fprintf(stderr, "espeak-phonemes: unknown voice %s\n", voice); return 1; }
	espeak_SetSynthCallback(on_synth);
	espeak_SetParameter(espeakRATE, rate_wpm, 0);
	espeak_SetParameter(espeakPITCH, pitch, 0);
	if (espeak_Synth(text, strlen(text) + 1, 0, POS_CHARACTER, 0, espeakCHARS_UTF8, NULL, NULL) != EE_OK) {
		fprintf(stderr, "espeak-phonemes: synthesis failed\n");
		return 1;
	}
	espeak_Synchronize();
	double total = (double)pcm_len / rate;
	if (!write_wav(wav_path, rate)) { fprintf(stderr, "espeak-phonemes: cannot write %s\n", wav_path); return 1; }

	FILE *f = fopen(tsv_path, "w");
	if (!f) { fprintf(stderr, "espeak-phonemes: cannot write %s\n", tsv_path); return 1; }
	fprintf(f, "start_s\tend_s\tphone\n");
	double cursor = 0.0;
	for (size_t i = 0; i < marks_len; i++) {
		double start = marks[i].t < total ? marks[i].t : total;
		/* events arrive in time order; of several at one time only the last one lasts */
		double end = i + 1 < marks_len && marks[i + 1].t < total ? marks[i + 1].t : total;
		if (end <= start || start < cursor) continue;
		if (start > cursor + 1e-6) fprintf(f, "%.4f\t%.4f\t_\n", cursor, start);
		fprintf(f, "%.4f\t%.4f\t%s\n", start, end, marks[i].name[0] ? marks[i].name : "_");
		cursor = end;
	}
	if (total > cursor + 1e-6) fprintf(f, "%.4f\t%.4f\t_\n", cursor, total);
	if (fclose(f) != 0) return 1;
	espeak_Terminate();
	return 0;
}
