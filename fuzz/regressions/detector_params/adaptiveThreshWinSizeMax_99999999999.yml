%YAML:1.0
---
adaptiveThreshWinSizeMax: 99999999999
