"""The episode WebSocket: its typed messages (:mod:`.messages`) and its route (:mod:`.route`)."""
