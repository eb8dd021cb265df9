"""What the server knows about the board: the mode table, the firmware guard, follow-ups."""
