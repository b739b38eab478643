!YAML:1.0
---
adaptiveThreshWinSizeMax: 2005
