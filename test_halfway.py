from brdfkit.contract import suite
TestHalfway = suite({"type": "halfway"}, plugin="halfway.py", variants=("llvm_ad_rgb",))
