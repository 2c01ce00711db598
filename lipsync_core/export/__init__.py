"""Curve exports (sampled CSV lives in `lipsync_core.clip`; engine-specific formats here)."""
