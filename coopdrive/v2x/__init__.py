"""The V2X message stack: J3224 SDSM, J2735 BSM and MAP in UPER (and JSON), SI-unit
messages, geodesy, the planner's object tokens and the radio channel.

What the env calls (each module documents its part):

- :class:`coopdrive.v2x.writer.SdsmWriter` - an RSU's SDSM source:
  ``objects_from_world(...)`` turns tracks into :class:`~coopdrive.v2x.messages.DetectedObject`,
  ``packer(now_s, objects_by_priority)`` fits them into a byte budget;
- :class:`coopdrive.v2x.channel.Channel` - ``due``, ``send``, ``deliver``, ``stats``;
- :func:`coopdrive.v2x.sdsm_received.receive_sdsm` - frame bytes -> the token builder's
  columns of an SDSM (its ``.sdsm()`` is what :func:`coopdrive.v2x.sdsm.decode_sdsm`
  returns, a :class:`~coopdrive.v2x.messages.Sdsm`);
- :func:`coopdrive.v2x.tokens.object_tokens` - received (or SI) SDSMs + the ego's (noisy)
  pose -> (M, 13) tokens and mask;
- :func:`coopdrive.v2x.mapdata.lane_polylines` - a MAP -> (Nl, Np, 2) lanes and mask;
- :mod:`coopdrive.v2x.send_path` - the RSU -> ego send path (track list, ordering, SDSM
  objects, replay context) that the env's RSUs and the log replay share.

Settings live in :mod:`coopdrive.v2x.config`; every error is a
:class:`coopdrive.v2x.errors.V2XError` naming the field.
"""
