"""stimuli: the study's character (a procedural head with morph targets), clips as glTF animations
and Live Link CSV, offscreen video of a clip, and the bit-stable stimulus set the study serves.
Built on lipsync_core; read by study_app through the set's files and manifest."""
