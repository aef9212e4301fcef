"""caster DepthEstimator `depth_anything`: Depth Anything (V1/V2, relative or metric) through transformers."""
