"""caster Segmenter `owlv2_sam2`: OWLv2 open-vocabulary boxes, SAM 2 masks, through transformers."""
