"""The lecture's joint-space interpolants (§4), one module per method."""
