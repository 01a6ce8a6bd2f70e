"""The live link: a face captured at one place, re-created with its wrinkles at others.

A frame travels as a few dozen named control values (model-based coding), never vertices;
every receiver's own rig makes the face. docs/live.md is the guide, docs/live-protocol.md the
wire format.

    protocol   the binary messages (schema, frame, end) and their decoder's faults
    vectors    the test vectors shared with the viewer's TypeScript codec
    tokens     rooms and HMAC-SHA256 tokens, the server's secret
    relay      rooms, one sender and many viewers each, everything bounded
    fanout     rooms across relay processes over Redis pub/sub
    record     each stream written as a capture file
    client     LiveSender and watch: the relay's clients, with reconnects
    replay     captures and timelines sent at their times
    livelink   Live Link Face (UDP, version 6) in
    vmc        VMC (OSC over UDP) in and out
    cli        shiwa room create, shiwa send, shiwa relay-vmc
"""
