"""tiffamily: a family of foreign drone-swarm simulators and an evaluation harness for the TIF
trust service, written by a team that sees only the service's public API (the proto and the
`tif_trust` Python package).

The pieces, in the order a flight uses them:

- `layouts`      how each member lays its state out in a radio message;
- `paths`        the mission's reference path (the virtual leader every drone knows);
- `controllers`  consensus, proportional-to-slot and a learned (imitation) policy;
- `members`      the seven simulators (three for development, four held out) and the closed
                 loop that flies one flight;
- `compromise`   what an attacker does to a link between broadcast and receipt, and when;
- `conditions`   changed test conditions: noise, speed, wind, drops, leave, join;
- `arms`         what sits between the radio and the controller: nothing, an oracle, a Kalman
                 gate, a median gate, and the TIF service (in `tif_arm`);
- `adaptive`     a white-box attacker that probes the receivers' detectors;
- `metrics`, `report`  counting and writing it all down.
"""
