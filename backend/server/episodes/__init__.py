"""Running study episodes: the simulation (:mod:`.sim`) in worker processes (:mod:`.workers`), the database
side (:mod:`.store`) and the per-connection loop that joins them to the WebSocket (:mod:`.runner`)."""
