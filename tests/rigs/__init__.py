"""Rigs that exist only for the tests (a new rig is its own files plus one registration)."""
