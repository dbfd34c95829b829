"""Pure control core: numpy and stdlib only; no clock, socket, thread or logging config."""
