"""A decoder for MCAP's well-known `json` message encoding (the recorder's own status), for the readers in tests/
that decode every message with the PyPI `mcap` reader."""
import json

from mcap.decoder import DecoderFactory


class JsonDecoderFactory(DecoderFactory):
    """Decodes `json` messages with Python's json; other encodings are left to other factories."""

    def decoder_for(self, message_encoding, schema):
        return json.loads if message_encoding == "json" else None
