%YAML:1.0
---
adaptiveThreshWinSizeMin: 3
adaptiveThreshWinSizeMax: 23
minMarkerPerimeterRate: 0.03
cornerRefinementMethod: 1
