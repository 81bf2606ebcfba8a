"""Collection-time setup: a Mitsuba variant must be set before the plugin modules
(imported by --doctest-modules) can define their mi.BSDF subclasses."""

import brdfkit

brdfkit.set_variant("llvm_ad_rgb")
