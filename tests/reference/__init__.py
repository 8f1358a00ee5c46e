"""Readable numpy transcriptions of the equations, for tests only (never imported by the
code under test): each production piece on floats is checked against its transcription here
(tests/unit/test_core_equivalence.py)."""
