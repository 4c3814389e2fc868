"""Limits checked before any work (a module of its own: the commands' ``--help`` imports it)."""

#: Frames declaring more pixels than this (16384 x 16384) are refused before any work
#: unless ``--max-pixels`` raises the limit: a 240 kB file can declare 30000 x 30000
#: (a decompression bomb), and nothing but the header is read before the limit.
MAX_PIXELS = 16384 * 16384
