"""Adapters between the wire/disk and ``messages``: no control maths here."""
