"""A tag's articulation beyond its viseme, below the solvers: the effort it is said with (JALI's
jaw and lip axes, `effort`), the emotion it carries (`emotion`), and the constraints of a tag with
both applied (`tagged`), which every method reads. The layer that sets them from a style and the
voice, and adds the face around the lips, is above the methods: `lipsync_core.expressive`.
"""
