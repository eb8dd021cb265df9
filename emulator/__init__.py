"""A faithful Python emulation of the Pioneer-3DX STM32 firmware, behind a real serial port."""
