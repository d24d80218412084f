"""Vehicle interfaces: navigation sensors in, thruster commands out (see :mod:`.base`)."""
