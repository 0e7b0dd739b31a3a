"""``agc-run`` as a service: signals, real-time setup, systemd, the operator's control socket."""
