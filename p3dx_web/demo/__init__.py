"""The demo's emulated board: in a child process of its own, its ground truth read in one place."""
