"""Start-up helpers the CLI uses: the board's port, the udev rule, the QR code, one-line errors."""
