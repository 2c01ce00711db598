"""Users' avatars, one link per file, each importing only those before it: `reading` (the glTF
document and its data), `conventions` (which face sets it carries), `retarget` (our rig onto a
face set), `face` (the convention chosen for a file; a clip as its morph weights), `weights` (the
sampled weights document the study plays), `export` (clips into the file), `render` (the file on
screen), `samples` (sample avatars made from our head), `inspection` (`lipsync character inspect`).
"""
