"""Depth controllers behind one interface: (estimate, reference, dt) -> thrust and internals."""
