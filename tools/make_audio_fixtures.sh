#!/usr/bin/env bash
# Regenerates the small audio fixtures used by crates/voca/tests/audio.rs.
#
# Every fixture holds a 1 kHz sine at half of full scale (channel 0 only for the multichannel
# files), so a test can check the length, the channel mix and the frequency after decoding.
# Lengths are chosen so that each file stays under 20 kB.
#
# Needs sox and ffmpeg. Output is deterministic (no dither, bit-exact ffmpeg muxers, no tags).
#
# Usage: tools/make_audio_fixtures.sh [output-dir]
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$root/crates/voca/tests/fixtures/audio}"
mkdir -p "$out"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

tone_hz=1000

# sox_tone FILE RATE SECONDS ENCODING BITS [CHANNELS]
# A 1 kHz sine at -6 dBFS; with CHANNELS > 1 the tone is in channel 0 and the others are silent.
sox_tone() {
    local file="$1" rate="$2" secs="$3" enc="$4" bits="$5" chans="${6:-1}"
    if [[ "$chans" == 1 ]]; then
        sox -D -n -r "$rate" -e "$enc" -b "$bits" -c 1 "$out/$file" \
            synth "$secs" sine "$tone_hz" vol 0.5
    else
        local remix="1"
        for ((c = 2; c <= chans; c++)); do remix="$remix 0"; done
        # shellcheck disable=SC2086
        sox -D -n -r "$rate" -e "$enc" -b "$bits" -c "$chans" "$out/$file" \
            synth "$secs" sine "$tone_hz" vol 0.5 remix $remix
    fi
}

# master RATE SECONDS -> path of a float WAV master for ffmpeg
master() {
    local path="$tmp/master_$1_$2.wav"
    sox -D -n -r "$1" -e floating-point -b 32 -c 1 "$path" synth "$2" sine "$tone_hz" vol 0.5
    echo "$path"
}

# ff INPUT OUTPUT ARGS... : bit-exact ffmpeg encode without metadata
ff() {
    local input="$1" output="$2"
    shift 2
    ffmpeg -hide_banner -loglevel error -y -i "$input" -map_metadata -1 \
        -fflags +bitexact -flags:a +bitexact "$@" "$out/$output"
}

# Integer and float PCM, read by hound.
sox_tone pcm_u8_16k.wav 16000 0.5 unsigned-integer 8
sox_tone pcm_s16_16k.wav 16000 0.5 signed-integer 16
sox_tone pcm_s24_16k.wav 16000 0.4 signed-integer 24
sox_tone pcm_s32_8k.wav 8000 0.5 signed-integer 32
sox_tone pcm_f32_8k.wav 8000 0.5 floating-point 32

# Sample rates.
sox_tone pcm_s16_8k.wav 8000 0.5 signed-integer 16
sox_tone pcm_s16_44k.wav 44100 0.2 signed-integer 16
sox_tone pcm_s16_192k.wav 192000 0.05 signed-integer 16

# Channel layouts: tone in channel 0, silence elsewhere.
sox_tone stereo_s16_16k.wav 16000 0.25 signed-integer 16 2
sox_tone 6ch_s16_8k.wav 8000 0.2 signed-integer 16 6

# Encodings hound does not read; decoded through symphonia.
ff "$(master 8000 0.25)" pcm_f64_8k.wav -c:a pcm_f64le
sox_tone pcm_f64_3ch_8k.wav 8000 0.1 floating-point 64 3
ff "$(master 8000 0.5)" mulaw_8k.wav -c:a pcm_mulaw
ff "$(master 8000 0.5)" alaw_8k.wav -c:a pcm_alaw
ff "$(master 16000 0.5)" ima_adpcm_16k.wav -c:a adpcm_ima_wav

# Compressed formats, decoded through symphonia.
ff "$(master 44100 0.5)" tone_vorbis_44k.ogg -c:a libvorbis -q:a 2
ff "$(master 44100 0.5)" tone_44k.mp3 -c:a libmp3lame -b:a 64k
ff "$(master 16000 0.5)" tone_16k.flac -c:a flac -sample_fmt s16
ff "$(master 48000 0.15)" tone_s24_48k.flac -c:a flac -sample_fmt s32 -bits_per_raw_sample 24

ls -l "$out"
